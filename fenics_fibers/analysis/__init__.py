"""Post-processing of experiments and simulations: critical strain, fold changes, microrheology,
the seed's energy estimators."""
