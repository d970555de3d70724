"""UA detection (chapter 2, sections 2.4-2.5).

* ``smoothing``: the smoothing unit of 2.4.1 (forward + backward exponential weights per section);
* ``features``: MA (2.20-2.21), V^2, delayed pedals, GR (2.23), the vector of 2.24, online too;
* ``lags``: tau_e and tau_b from plant step responses; ``fnn``: false nearest neighbours;
* ``baselines`` (Table 2.2), ``rules`` (2.25-2.26, Table 2.3);
* ``sequential``: the multilayer sequential detector of 2.4.4 (numpy forward pass); ``train``:
  its torch training, files and command; ``online``: the ``Detector`` slot class and
  ``detect_trace``; ``default``: the trained detector shipped in ``default/``;
  ``protocol``: the repeated split of 2.5.1 with a Markdown report; ``sim_protocol``: the
  simulator-set protocols of 2.5.2 (Table 2.7, leave-one-out, styles, the real-time tests);
* ``metrics``: 2.18-2.19, 2.27-2.30 and intervals; ``cusum``: the known-size optimal test;
  ``limit``: the cascade's reaction time against it at equal false alarms (its report);
* ``data``: data-set folders to points; ``synthetic``: scripted drives on the full vehicle.

Importing this package is light: nothing is imported here, and the modules need numpy, scipy
and pandas only. scikit-learn is imported inside ``baselines.make_baseline`` and torch inside the
functions of ``train`` that train, save or load.
"""
