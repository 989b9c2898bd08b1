//! Ray-space operators of matrix optics (paper section 3) and optical bench descriptions.
