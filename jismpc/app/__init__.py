"""The application: the walk loop, CLI, campaigns, sweeps, experiments, plots and the replay."""
