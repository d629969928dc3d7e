//! The copied fixtures are present with their provenance.

#[test]
fn fixtures_are_copied_with_provenance() {
    let files = ptm_tests::ptm_fixtures();
    assert_eq!(files.len(), 5, "{files:?}");
    for dir in ["encoded-8x5", "ptmfitter-8x5"] {
        assert!(ptm_tests::fixture(dir).join("PROVENANCE.md").is_file());
    }
}
