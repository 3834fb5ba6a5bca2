import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def legs22():
    from biomimic.bodies import load_body

    return load_body("legs22")


@pytest.fixture(scope="session")
def walk():
    from biomimic.motion.library import load_motion

    return load_motion("walk", "legs22")
