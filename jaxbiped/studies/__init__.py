"""The paper's studies (section IV) as batched computations."""
