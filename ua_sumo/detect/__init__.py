"""UA detection (chapter 2): smoothing, features, baselines, the multilayer sequential
detector, metrics, and the CUSUM limit.

Importing this package is light: numpy, scipy and pandas only. scikit-learn is imported inside
``baselines.make_baseline`` and torch inside ``train`` (training, saving, loading) when asked.
"""
