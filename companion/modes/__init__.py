"""Contact modes (stabilize, retreat, approach, slide, resume) and their manager."""
