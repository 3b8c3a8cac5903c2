"""The topology: schema, checks, events and expectations as data, loading and variants."""
