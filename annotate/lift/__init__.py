"""Lifting 2D Grasp-Anything labels to 6-DoF: the depth convention, the lift, the filters, the 2D layout.

Public names are re-exported lazily (``from annotate.lift import X`` imports X's module on first use),
so importing one module of the package does not import the others."""

from model.exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "lift_convention": ('focal_length', 'intrinsics', 'back_project', 'project', 'wrap_theta', 'rect_to_pose', 'pose_centre', 'pose_to_rect', 'describable',),
    "lift": ('LiftedObject', 'LiftedScene', 'scene_seed', 'cloud_from_depth', 'dense_surface', 'centre_depth', 'lift_rects', 'lift_geometry',),
    "grasp_filters": ('apply_filters', 'filter_scene',),
    "grasp_checks": ('surface_samples', 'palm_boxes', 'points_in_palm', 'above_table', 'GraspChecker',),
    "ga2d_io": ('write_image', 'write_depth', 'write_mask', 'write_rects', 'write_prompts', 'write_truth', 'GA2DScene', 'GA2DDataset',),
})
