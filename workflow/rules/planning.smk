# Stage: planning (power analysis on simulated designs). See docs/ARCHITECTURE.md.
