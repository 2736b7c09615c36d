"""gt_ident package."""
