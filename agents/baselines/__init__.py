"""The non-learned tuners: zone tables, atlas search, condition estimators and identification."""
