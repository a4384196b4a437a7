"""Neural networks: layers, heads, training, and loading local weights."""
