"""Star catalogs: the Gaia list, the bright list G7.5, the pair catalog D7.5, cone search."""
