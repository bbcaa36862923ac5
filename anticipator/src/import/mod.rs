//! Importers: real data in, episodes and feature sequences out.
