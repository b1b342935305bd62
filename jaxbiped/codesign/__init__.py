"""Co-design: derivatives of gait metrics with respect to physical parameters."""

from .gradients import optimal_cot as optimal_cot
