"""XML setups and models: schemas, readers, writers and templates."""
