"""Model-selection and evaluation scripts (not the product; see README.md). Run each from the repository root as
``python -m experiments.NAME``."""
