"""Recording sessions to MCAP and replaying them: `tatic record`, `tatic replay`, the demo's
`demo.mcap`. See docs/recording.md."""
