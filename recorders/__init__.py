"""recorders: capture pin-mic audio, cameras and SO-101 joints into MicCheck episodes."""
