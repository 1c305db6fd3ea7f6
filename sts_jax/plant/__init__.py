"""The plant: anthropometry and the MJCF writer, model loading (joint map, traced ``PlantParams``), and the
simulator interface with its backends (``mjx``: MuJoCo MJX, the reference; ``planar``: closed form; ``backend``:
their common base).
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "anthropometry": "", "backend": "", "mjcf_build": "", "mjx": "", "model": "", "planar": "", "simulator": "",
    "RHO_ALUMINIUM_6061": "anthropometry", "G": "anthropometry", "TORQUE_LIMITS_NM": "anthropometry",
    "JOINT_RANGES_DEG": "anthropometry", "ExoLink": "anthropometry", "CAD_FRAME": "anthropometry",
    "EXO_LINKS": "anthropometry", "EXO_TOTAL_MASS": "anthropometry", "EXO_LINK_SEGMENT": "anthropometry",
    "exo_box_dimensions": "anthropometry", "box_inertia": "anthropometry", "Segment": "anthropometry",
    "DE_LEVA_STATURE": "anthropometry", "DE_LEVA_MALE": "anthropometry", "SUBJECT_MASS": "anthropometry",
    "SUBJECT_HEIGHT": "anthropometry", "ANKLE_HEIGHT": "anthropometry", "ARMS_POSTURE": "anthropometry",
    "segment_mass": "anthropometry", "segment_length": "anthropometry", "segment_inertia": "anthropometry",
    "SHOULDER_BELOW_CERVICALE": "anthropometry", "HEEL_BEHIND_ANKLE": "anthropometry",
    "SagittalPart": "anthropometry", "sagittal_parts": "anthropometry", "LumpedBody": "anthropometry",
    "lumped_chain": "anthropometry",
    "MJCF_DIR": "mjcf_build", "LATERAL_SIGN": "mjcf_build", "EXO_HIP_HALF_WIDTH": "mjcf_build",
    "HUMAN_HIP_HALF_WIDTH": "mjcf_build", "CAD_QUAT": "mjcf_build", "IDENTITY": "mjcf_build",
    "exo_xml": "mjcf_build", "human_exo_xml": "mjcf_build", "MODELS": "mjcf_build",
    "PlantBackend": "backend",
    "apply_params": "mjx", "MjxSimulator": "mjx",
    "SEGMENTS": "model", "mjcf_path": "model", "JointMap": "model", "joint_map": "model", "PlantParams": "model",
    "RigidParts": "model", "Plant": "model", "load": "model", "PARAM_RULES": "model", "params_valid": "model",
    "check_params": "model", "default_params": "model", "BodyProperties": "model", "body_properties": "model",
    "plant_mass": "model",
    "PlanarState": "planar", "PlanarModel": "planar", "PlanarTree": "planar", "check_model": "planar",
    "PlanarSimulator": "planar",
    "Simulator": "simulator", "make": "simulator",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
