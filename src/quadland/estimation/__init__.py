"""State estimation: the EKF of §5.3.3.

:mod:`quadland.estimation.ekf` (:class:`~quadland.estimation.ekf.Ekf`: ``predict``,
``update``, ``try_predict``, ``try_update``, ``estimate``, ``quality``),
:mod:`quadland.estimation.config` (:class:`~quadland.estimation.config.EkfConfig`),
:mod:`quadland.estimation.models` (process and measurement models),
:mod:`quadland.estimation.history` (the replay buffer for late measurements).
"""
