"""The tatic daemon: the service loop (service), the disassembly mission (mission), intent
engines (engine), and the demo (demo, report). The wire formats and Zenoh sessions it speaks
are `tatic.protocol`."""
