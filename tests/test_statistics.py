

def test_a_test_value_next_to_its_bound_is_printed_apart_from_it():
    from theograph.statistics import test_value_text

    crit = 3.2905267
    assert test_value_text(2.5, crit) == "2.50" and test_value_text(-4.123, crit, signed=True) == "-4.12"
    assert test_value_text(3.2899, crit, signed=True) == "+3.2899"  # not "+3.29", which reads as the bound
    assert test_value_text(3.29051, crit) == "3.29051"
    assert float(test_value_text(3.29051, crit)) < crit < float(test_value_text(3.29054, crit))
