"""Export a trained policy to ONNX and to dependency-free C99 (float and int8), and measure its footprint."""
