"""Producing and correcting grasp labels: synthetic scenes, 2D->6D lifting, review, export."""
