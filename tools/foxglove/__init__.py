"""Foxglove around binswarm: the layout file for the app, the playback server of `swarm replay
--foxglove` and a WebSocket client that speaks the Foxglove protocol (the bench's and the tests'
subscriber). What is drawn is swarm.net.scene's."""
