"""The library's defaults, in one place that imports nothing (so that the `escape-jax`
parser can show and use them without importing JAX).

The library functions take their defaults from here (`escape_jax.solve`, `Sweep`,
`applicability`, `run_study`, `fit_corrections`), and so does the command line.
"""

# escape_jax.solve
DEFAULT_RTOL = 1e-13
DEFAULT_ATOL = 1e-13
DEFAULT_MAX_STEPS = 2**24
# Tolerances below this cannot be met in float64 (measured: atol = 1e-300 exhausts 2^24
# steps at eps = 6e-4, where 1e-16 takes 2,000).
MIN_TOL = 1e-16
# Trajectories per bucket and device. On a CPU core, 128 keeps a bucket's Runge-Kutta
# stages in cache (measured on the standard sweep: 64 -> 1.03 s, 128 -> 0.87 s,
# 256 -> 1.10 s on two cores); a GPU wants thousands of lanes to fill it.
DEFAULT_BUCKET_SIZE = {"cpu": 128, "gpu": 4096, "tpu": 4096}

# escape_jax.Sweep: pairs per checkpoint.
DEFAULT_CHUNK_SIZE = 2048

# escape_jax.applicability / applicability_table: the lower end of the eps search (the
# upper end is Battin's limit 1/sqrt(20), escape_jax.EPS_BATTIN_MAX).
DEFAULT_EPS_MIN = 1e-8

# The study (escape_jax._workflows.study.run_study, `escape-jax study`).
DEFAULT_STUDY_A_POINTS = 120
DEFAULT_STUDY_GRID_POINTS = 40
DEFAULT_STUDY_REAL_POINTS = 40  # thrust values of the real spacecraft stage
DEFAULT_STUDY_STRATEGY_POINTS = 24  # eps values of the steering laws' comparison

# escape_jax.fit_corrections (`escape-jax fit`).
DEFAULT_FIT_RANGE = (1e-6, 0.1)
DEFAULT_FIT_DEGREE = 6
DEFAULT_FIT_RIPPLE_DEGREE = 8
DEFAULT_FIT_SAMPLES = 600
DEFAULT_FIT_HOLDOUT = 300
DEFAULT_FIT_STEPS = 200
DEFAULT_FIT_SEED = 0
# The optimizer: `fit_corrections` defaults to optax.lbfgs(); the command line offers
# adam too, at this learning rate.
DEFAULT_FIT_OPTIMIZER = "lbfgs"
DEFAULT_FIT_LEARNING_RATE = 1e-4

# escape_jax.fit_kappa_corrections (`escape-jax fit --kappa`): the forms for a finite
# exhaust velocity over (eps, kappa = v0/c).
DEFAULT_KAPPA_FIT_EPS_RANGE = (1e-5, 0.1)
DEFAULT_KAPPA_FIT_KAPPA_RANGE = (0.0, 2.0)
DEFAULT_KAPPA_FIT_DEGREE = 8
DEFAULT_KAPPA_FIT_KAPPA_DEGREE = 3
DEFAULT_KAPPA_FIT_RIPPLE_DEGREE = 10
DEFAULT_KAPPA_FIT_RIPPLE_KAPPA_DEGREE = 2
DEFAULT_KAPPA_FIT_SAMPLES = 1200
DEFAULT_KAPPA_FIT_HOLDOUT = 300
# The pairs reach this factor above the top of the eps range, so that the top is not
# the edge of the fitted series, where it extrapolates (fitted up to eps = 0.1 exactly:
# 2.2e-3 on the revolutions, 9.6e-4 on delta-v at eps = 0.1, kappa = 2; up to 0.15:
# 8.6e-5 and 7.5e-5 on the edges of the range, benchmarks/corrections_kappa.py).
DEFAULT_KAPPA_FIT_OVERSHOOT = 1.5
DEFAULT_KAPPA_FIT_STEPS = 200
DEFAULT_KAPPA_FIT_SEED = 0
