"""Renderers and writers: tables, figures, the posture sequence and the staged atomic write of a study.
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "figures": "", "outputs": "", "posture": "", "tables": "",
    "DPI": "figures", "CONTROLLER_COLORS": "figures", "OTHER_CONTROLLER_COLORS": "figures", "LAW_COLORS": "figures",
    "REFERENCE_COLORS": "figures", "JOINT_TITLES": "figures",
    "save_figure": "figures", "plot_reference": "figures", "plot_tracking": "figures",
    "plot_metric_bars": "figures", "plot_torques": "figures", "plot_cost_curve": "figures",
    "plot_alpha_vs_weight_ratio": "figures", "plot_alpha_vs_weight_ratios": "figures",
    "plot_cost_curves": "figures", "plot_alpha_vs_level": "figures", "plot_com_paths": "figures",
    "FILES": "outputs", "scenario_line": "outputs", "tables_markdown": "outputs", "clean_stale_staging": "outputs",
    "staged": "outputs", "write_all": "outputs", "COMBINED_FILES": "outputs", "headline": "outputs",
    "combined_markdown": "outputs", "write_combined": "outputs", "write_summary": "outputs",
    "REALISM_FILES": "outputs", "realism_markdown": "outputs", "write_realism": "outputs",
    "posture_points": "posture", "plot_posture_sequence": "posture", "render_posture_sequence": "posture",
    "JOINT_METRICS": "tables", "SUMMARY_METRICS": "tables", "METRIC_LABELS": "tables", "SIDE_NOTE": "tables",
    "to_jsonable": "tables", "write_json": "tables", "metrics_table": "tables", "summary_table": "tables",
    "write_csv": "tables", "format_value": "tables", "markdown_table": "tables", "joint_type_value": "tables",
    "paper_comparison": "tables", "paper_comparison_markdown": "tables", "rmse_reduction": "tables",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
