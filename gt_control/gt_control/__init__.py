"""gt_control package."""
