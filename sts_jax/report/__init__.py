"""Renderers and writers: tables, figures, the posture sequence and the staged atomic write of a study.
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "figures": "", "posture": "", "tables": "", "write": "",
    "DPI": "figures", "CONTROLLER_COLORS": "figures", "OTHER_CONTROLLER_COLORS": "figures", "LAW_COLORS": "figures",
    "REFERENCE_COLORS": "figures", "JOINT_TITLES": "figures", "save_figure": "figures", "finish_figure": "figures",
    "plot_reference": "figures", "plot_tracking": "figures", "plot_metric_bars": "figures",
    "plot_torques": "figures", "plot_cost_curve": "figures", "plot_alpha_vs_weight_ratio": "figures",
    "plot_alpha_vs_weight_ratios": "figures", "plot_cost_curves": "figures", "plot_alpha_vs_level": "figures",
    "plot_com_paths": "figures",
    "posture_points": "posture", "plot_posture_sequence": "posture", "render_posture_images": "posture",
    "plot_posture_images": "posture", "render_posture_sequence": "posture",
    "JOINT_METRICS": "tables", "SUMMARY_METRICS": "tables", "METRIC_LABELS": "tables", "SIDE_NOTE": "tables",
    "to_jsonable": "tables", "write_json": "tables", "metrics_table": "tables", "summary_table": "tables",
    "write_csv": "tables", "format_value": "tables", "markdown_table": "tables", "joint_type_value": "tables",
    "paper_comparison": "tables", "paper_comparison_markdown": "tables", "rmse_reduction": "tables",
    "MANIFEST": "write", "Renderer": "write", "OutputBusy": "write", "OutputError": "write",
    "check_writable": "write", "locked": "write", "recover": "write", "written_by": "write", "write_run": "write",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
