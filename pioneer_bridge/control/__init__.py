"""The paper's dual fuzzy navigation controller: pure, one call per robot cycle."""
