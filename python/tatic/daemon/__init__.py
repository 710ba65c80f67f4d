"""The tatic daemon: wire formats (wire), Zenoh I/O (net), the service loop (service),
the disassembly mission (mission), intent engines (engine), and the demo (demo, report)."""
