"""Analysis of speed fields: congested regions and the stylized facts of their waves."""
