"""File formats and storage: missions (one module per format), parameter and model files, logs, atomic storage."""
