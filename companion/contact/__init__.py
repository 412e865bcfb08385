"""Contact detection, contact point and normal, and the wall map."""
