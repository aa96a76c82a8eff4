"""What every pneumatic_axis package shares: the topic contract, the wire codec, parameter reading, the node runtime, diagnostics, timing statistics, the reference buffer and the velocity filter."""
