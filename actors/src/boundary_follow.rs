//! The boundary-follow actor: approaches an obstacle, follows its boundary, fits lines and corners until the outline closes (paper §III-B, §III-C).
