"""Estimator back-ends behind one protocol: the registry, the EKF back-end (the paper's
filter with graphnav's extensions), the baselines, the rechain adapter, and the GTSAM
smoother (:mod:`graphnav.estimators.smoother`)."""
