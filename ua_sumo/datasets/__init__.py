"""Labelled data sets of section 2.2-2.5: the car-following set, its loop, and data cards."""
