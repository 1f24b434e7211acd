"""Detection and tracking: people boxes, their 2D joints, which joints are in view, track numbers."""
