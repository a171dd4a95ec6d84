"""Action segmentation feeding the supervisor (thesis chapter 3). Work in progress."""
