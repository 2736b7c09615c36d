"""gt_sim package."""
