"""Teaching logs, their augmentation in time, and training datasets."""
