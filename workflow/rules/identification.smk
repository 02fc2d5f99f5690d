# Stage: identification (see docs/ARCHITECTURE.md). Rules are added by the stage's owner.
