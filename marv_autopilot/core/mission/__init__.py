"""Missions in the core: the items (``items``), what AUTO needs of them (``checks``) and their order (``sequencer``)."""
