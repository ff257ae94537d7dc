//! The variable-resolution cognitive map: pure code for paper §III-B to §III-E.
