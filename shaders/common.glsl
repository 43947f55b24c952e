// placeholder so the package has data until the stages land

