"""The robot.yaml loader every node and tool shares: the file's block, nested and flattened."""
import pytest
import yaml

from snakeboard_gaits.config import config_path, load_parameters, parameter_block

DOCUMENT = {'/**': {'ros__parameters': {'system': 'vis', 'H': 0.1,
                                        'can': {'control_rate': 200.0, 'cia402': {'master_id': 127}}}}}


def test_block_is_nested_as_written_and_flattened_with_dotted_names(tmp_path):
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(DOCUMENT))
    assert parameter_block(path) == DOCUMENT['/**']['ros__parameters']
    assert load_parameters(path) == {'system': 'vis', 'H': 0.1, 'can.control_rate': 200.0,
                                     'can.cia402.master_id': 127}


def test_default_is_the_package_robot_yaml():
    assert config_path().name == 'robot.yaml' and config_path().parent.name == 'config'
    assert load_parameters() == load_parameters(config_path())
    assert 'system' in load_parameters()


@pytest.mark.parametrize('text', ['', '3\n', '/**: 3\n', '/**:\n  ros__parameters: [1, 2]\n',
                                  'gait_generator:\n  ros__parameters: {rate: 1.0}\n'])
def test_a_file_without_the_block_is_a_clear_error(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=r'no "/\*\*: ros__parameters:" block'):
        parameter_block(path)
    with pytest.raises(ValueError, match='bad.yaml'):
        load_parameters(path)
