"""How doubtful a lifted grasp is: the cloud's margins, the model's opinion, the fitted doubt model.

Public names are re-exported lazily (``from annotate.doubt import X`` imports X's module on first use),
so importing one module of the package does not import the others."""

from model.exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "doubt_features": ('point_labels', 'cloud_normals', 'LazyNormals', 'grasp_centres', 'grasp_distance', 'rect_distance', 'rect_duplicates', 'grasp_features',),
    "doubt": ('Doubt', 'terms', 'surprisal', 'DoubtModel', 'fit', 'save', 'load',),
    "model_opinion": ('ModelOpinion',),
    "scene_doubt": ('object_parts', 'score_scene',),
})
