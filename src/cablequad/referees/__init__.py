"""Independent referees for the model: other engines built from their own description of the same physics."""
