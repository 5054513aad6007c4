"""miccheck_models: models trained from MicCheck dataset views (Mel-CNN classifier, ACT policy)."""
