"""binswarm's tools around the core: benchmark, recordings (reading, analysis, replay, export,
recovery), plots, the paper's published tables and the behaviour-identity check."""
