"""Analysis tools: averaging theory of Section 2.5."""
