# every command in the order run (from the repository root; datasets/field imported as in 2026-12-18-field-photos)
berrydata collect --recipe field --out datasets/field-recipe
berrydet train datasets/field-recipe --out runs/det-field-s8
