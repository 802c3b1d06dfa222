"""Reviewing labels: the review store, the doubt-ordered queue, its measurement, the export, a Grasp-Anything-6D
dataset's own grasps imported for review, and planted 6-D errors to measure a queue with.

Public names are re-exported lazily (``from annotate.review import X`` imports X's module on first use),
so importing one module of the package does not import the others."""

from model.exports import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "review_store": ('ReviewError', 'ReviewConflict', 'GraspReview', 'default_store_path', 'open_store', 'ReviewStore',),
    "review_queue": ('QueueEntry', 'review_queue', 'ErrorsLeft', 'store_errors_left',),
    "queue_measure": ('KindCounts', 'found_in_prefix', 'measure_orders', 'ExportSimulation', 'simulate_review',),
    "export": ('ExportReport', 'export_reviewed',),
    "ga6d_import": ('ImportReport', 'import_dataset', 'review_store_for',),
    "plant_noise": ('PlantedGrasp', 'PlantReport', 'plant_dataset', 'plant_scene', 'read_truth',),
})
